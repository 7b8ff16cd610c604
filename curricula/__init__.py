"""Curricula: how mu advances (`threshold`) and how mu maps onto each task's parameters."""
