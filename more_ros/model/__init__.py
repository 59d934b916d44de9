"""The MoRE model: Fuyu backbone + MixLoRA (more.py, lora.py), action tokens (tokens.py),
checkpoints (checkpoint.py), the policy API (policy.py) and its benchmark (bench.py)."""
