"""Scripted experts (one per task family) and sub-optimal policies over privileged sim state."""
