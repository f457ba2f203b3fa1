model InitFixedFalseDiscrete "discrete variables with fixed = false: set by the initial equations, then by a when-clause"
  Real x(start = 2.6, fixed = true);
  discrete Integer k(start = 1, fixed = false);
  discrete Real T0(fixed = false);
  Boolean on(fixed = false);
initial equation
  k = integer(2*x);
  T0 = 0.5*k;
  on = x > 2;
equation
  when x < 1 then
    k = pre(k) - 1;
    T0 = time;
    on = false;
  end when;
  der(x) = if on then -k*x else -x;
end InitFixedFalseDiscrete;
