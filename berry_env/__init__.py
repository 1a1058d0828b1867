"""berry_env"""
