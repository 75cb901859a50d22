"""Jinja2 templates of synth's backends (installed as the package synth.templates)."""
