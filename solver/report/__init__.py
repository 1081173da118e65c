"""``mancal reproduce``: the thesis's results recomputed and what goes beyond them."""
