"""The version of synth: one place, read by the manifest and `synth --version`."""

__version__ = "0.1.0"
