"""Model files (TOML): a system's state variables, estimators, deployments, constants, GSVs and
composites, checked with every problem's file:line:column (docs/model-files.md). Above
``gsv.deploy`` (a model builds one deployment's graphs wired to a :class:`~gsv.Deployment`),
below the CLI."""

from ._model import Built, Model, ModelError, Problem, dumps, load_model, loads

__all__ = ["Built", "Model", "ModelError", "Problem", "dumps", "load_model", "loads"]
