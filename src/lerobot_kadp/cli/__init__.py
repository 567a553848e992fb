"""Console scripts of lerobot-kadp."""
