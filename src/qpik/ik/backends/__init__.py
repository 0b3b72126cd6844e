"""QP backends: one module per backend, the common adapter base and the registry (the
single source of backend names)."""
