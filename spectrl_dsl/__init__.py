"""spectrl_dsl: a compiler and interpreter for inductive RL tasks written in SPECTRL.

The public API (each stage is its own module; see docs/design.md):

* ``compile_source(text)`` / ``compile_file(path)``: .spec -> abstract-graph IR
* ``check_source(text)``: every static error (parse, check, build the IR, validate the
  instances), without keeping the IR
* ``load_generator(path)``: a trained policy generator from its artifact
* ``train(spec, ...)``: train a policy generator (docs/api.md), returned loaded
* ``evaluate(generator, i, n_episodes)``: instance ``i``'s controller run in its
  gymnasium env (``generator.make_env(i)``, ``generator.controller(i)``)
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__", "check_source", "compile_source", "compile_file", "load_generator",
           "train", "evaluate"]


def __getattr__(name: str):
    # Lazy: importing the package must not import torch (the compile stage is torch-free).
    if name in ("check_source", "compile_source", "compile_file"):
        from . import pipeline
        return getattr(pipeline, name)
    if name == "load_generator":
        from .generator import load_generator
        return load_generator
    if name in ("train", "evaluate"):
        from . import api
        return getattr(api, name)
    raise AttributeError(f"module 'spectrl_dsl' has no attribute {name!r}")
