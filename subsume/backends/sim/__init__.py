"""The pymunk simulator backend."""
