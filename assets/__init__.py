"""MJCF models and scenes shipped with mjx-skills."""
