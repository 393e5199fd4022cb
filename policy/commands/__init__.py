"""CLI plug-ins of the policy (discovered by rotri_exec.cli)."""
