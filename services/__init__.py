"""The four services of the training system; each is `main(config, ctx)` over the shared library."""
