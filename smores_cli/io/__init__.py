"""The imperative shell's file side: YAML/JSON in, JSON out, schemas, atomic writes.

Imports the core (:mod:`smores_cli.model` and friends); the core never imports this.
"""
