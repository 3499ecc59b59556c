# Convenience targets; ./dev does the work (and the set-up).
.PHONY: demo test test-fast bench lint
demo test test-fast bench lint:
	./dev $@
