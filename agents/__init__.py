"""Policies for the berry_env envs, in three layers that import downwards only:
``agents.inference`` (what acts), ``agents.evaluation`` (what measures) and ``agents.training``
(what makes policies); ``agents/policies/`` holds the shipped models and their configs."""
