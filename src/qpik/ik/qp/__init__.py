"""The QP layer: task and limit terms, the workspace that owns the tick's memory, the
assembler that fills it and the compiled kernels that compute it."""
