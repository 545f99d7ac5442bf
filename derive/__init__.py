"""slamjac: symbolic derivation, audit and code generation for SLAM error terms."""

__version__ = "0.1.0"
