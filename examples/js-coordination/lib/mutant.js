// The one switch of the mutation corpus (mutants.json): `OSTLAB_MUTANT=<id>` plants one bug.
// Each mutation point of the implementation asks `mutant('<id>')` at exactly one place; with the
// variable unset every call is false and the implementation is the correct one.
'use strict';

const ACTIVE = process.env.OSTLAB_MUTANT || '';

/** Whether mutant `id` is the one planted in this process. */
function mutant(id) {
  return ACTIVE === id;
}

module.exports = { mutant, ACTIVE };
