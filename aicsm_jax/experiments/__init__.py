"""The experiments of the thesis's chapter 5, one module per section."""
