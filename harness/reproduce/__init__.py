"""``pmarm reproduce``: :mod:`.run` (experiments → numbers) and :mod:`.report` (numbers → markdown)."""
