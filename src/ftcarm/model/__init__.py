"""The arm model: the kinematic tree (ArmModel) and its readers (DH tables, URDF, tree TOML)."""
