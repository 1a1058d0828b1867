"""The PyBullet world: the gripper body, the plant, the scene and their physics."""
