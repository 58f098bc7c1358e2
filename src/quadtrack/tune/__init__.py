"""``quadtrack tune``."""
