"""Offline RL training of MoRE: objectives (losses.py), the trainer (trainer.py) and an
in-memory synthetic dataset with the dataset item contract (synthetic.py)."""
