# Names vulture cannot see being used: hooks that Python, IPython or sympy call by name.
# Kept short on purpose (.ci/run runs vulture over src/flatctl with this file).
_.__getattr__  # module __getattr__ (PEP 562): the lazy public door
_.__dir__  # module __dir__ (PEP 562)
_._repr_latex_  # IPython/Jupyter display
_._repr_html_  # IPython/Jupyter display
_._repr_png_  # IPython/Jupyter display
_.fdiff  # sympy: the derivative of a Function subclass
_._eval_rewrite_as_ceiling  # sympy: rewrite(ceiling)
_.nargs  # sympy: the arity of a Function subclass
argindex  # sympy's fdiff(self, argindex) signature
signum  # signal handler signature (signum, frame)
frame  # signal handler signature (signum, frame)
_.diagnostic  # FeedbackLaw/PredictiveLaw.diagnostic(name): public, shown in the docstring example
_.cost_to_go  # LQRTracker.cost_to_go: a documented attribute (the Riccati P along the reference)
_._unresolved  # verify._checker: rules dispatched by name ("_" + step.rule)
_._identity  # verify._checker: rules dispatched by name
_._trig_zero  # verify._checker: rules dispatched by name
