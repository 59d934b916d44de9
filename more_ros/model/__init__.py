"""The MoRE model: Fuyu backbone + MixLoRA (more.py, lora.py), action tokens (tokens.py), built-in
priors (letters.py glyph affinity, colours.py colour grounding, where.py), checkpoints
(checkpoint.py), the policy API (policy.py), instruction normalisation (normalise.py) and the VLA
node's core (vla_session.py)."""
