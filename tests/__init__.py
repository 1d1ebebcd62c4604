"""railstep's tests; the modules not named test_* are helpers the tests share."""
