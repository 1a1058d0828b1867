"""stable-baselines3 policies for the alignment and swallowing phase in dense clusters."""
