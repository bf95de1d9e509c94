"""Simulators of the sampled-data depth loop: the one loop law, its plants and batches."""
