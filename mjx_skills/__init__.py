"""mjx-skills: curriculum learning of agile quadruped skills on MuJoCo MJX."""

__version__ = "0.1.0"
