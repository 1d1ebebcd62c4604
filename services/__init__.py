"""railstep's services: one package each, a pure core beside a thin process shell."""
