"""Datasets stage: the grasp-throw dataset contract, validation, Hub publishing, inspection."""
