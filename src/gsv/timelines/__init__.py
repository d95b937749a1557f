"""Timelines and state variables: relationships as functions of time."""

from ._state_variable import StateVariable, as_times

__all__ = ["StateVariable", "as_times"]
