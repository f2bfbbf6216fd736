"""Code the tests share that is not part of the cgtl_lr package."""
