"""The pshev compiler: AST -> flat model -> DAE -> causal blocks -> code -> results."""
