"""Batched highway traffic engine: B straight multi-lane roads stepped in lockstep (highway-env models)."""
