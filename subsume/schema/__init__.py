"""The configuration schema: the strict base model, the plug-ins' base configs, the robot and
arena models, loading YAML with FILE:LINE:COL errors. A leaf: it imports nothing that runs a
robot.
"""
