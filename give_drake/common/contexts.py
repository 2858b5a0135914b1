"""Read a LeafSystem's state from either its own context or the root context
of a diagram that holds it (the episode record's readers get the root)."""


def own_context(system, context):
    """``context`` if it belongs to ``system``, else ``system``'s subcontext of
    the root ``context``."""
    try:
        system.ValidateContext(context)
    except RuntimeError:
        return system.GetMyContextFromRoot(context)
    return context
