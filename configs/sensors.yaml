# IR sensing (berry_env.perception.ir_sensor.IRSensorSpec fields; see there for sources)
led_filter: true          # the paper's LED-on minus LED-off sunlight filter (Sec. IV-A)
read_noise: 1.5           # [ADC counts] std of one read
full_sun_ambient: 600     # [ADC counts] full direct sunlight, LED off
signal_at_peak: 900       # [ADC counts] berry at 2.5 mm
falloff_exponent: 3.5     # shape of the TCRT5000 distance curve
adc_full_scale: 1023      # 10-bit ADC
calibration: measured     # measured: simulate the paper's calibration test (Fig. 5b); ideal: noise-free

# the platform camera's detection stream, obs_mode="camera" of the Pick envs
# (berry_env.perception.camera_stream.CameraStreamSpec fields; see there for sources)
camera_rate_hz: 10.0               # [Hz] images a second (a whole divisor of the 20 Hz control rate)
camera_latency_s: 0.1              # [s] from an image to its detection's report
camera_correlation_time_s: 0.3     # [s] correlation time of the detection error
camera_max_hidden: 0.8             # [-] hidden fraction above which an image gives no detection
