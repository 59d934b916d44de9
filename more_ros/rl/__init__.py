"""Offline RL training of MoRE: objectives (losses.py), the trainer (trainer.py), a critic fitted on a
policy's frozen features (feature_critic.py) and an in-memory synthetic dataset with the dataset item
contract (synthetic_dataset.py)."""
