"""Tasks: what counts as success and how it is rewarded."""
