"""Code-generation backends: one folder per target language (``c``, ``python``)."""
