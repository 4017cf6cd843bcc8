"""Symbolic derivation, code generation and the numeric model."""
from mobman.model.derive import SymbolicModel as SymbolicModel, derive as derive
from mobman.model.model import Model as Model
from mobman.model.params import ParameterSet as ParameterSet

__all__ = ["Model", "SymbolicModel", "derive", "ParameterSet"]
