"""The gym_kadp tasks, one module each."""
