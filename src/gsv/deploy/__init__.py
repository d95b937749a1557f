"""Deployments: basis and proxy state variables and graphs replicated across processes (the
paper's deployments). Above ``gsv.io``, below the CLI; nothing below imports it."""

__all__: list[str] = []
