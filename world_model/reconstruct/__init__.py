"""Depth refinement by normal integration and 4D scene reconstruction."""
