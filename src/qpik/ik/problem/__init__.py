"""The problem's vocabulary: tasks, limits, contacts, the support polygon, acceleration
bounds, collision avoidance, and the one :class:`Problem` value that holds them."""
