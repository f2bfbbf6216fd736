"""Test support: a local Hugging Face Hub protocol server and helpers to point clients at it."""
