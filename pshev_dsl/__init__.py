"""pshev: the .pshev language (grammar, parser, AST, diagnostics, library path) and its surface."""
__version__ = "0.1.0"
