/* sh_internal.h — internals shared by the SH sources (not installed). */
#ifndef DYNEM_SH_INTERNAL_H
#define DYNEM_SH_INTERNAL_H

/* All bands² basis values at the unit direction (x, y, z), no argument checks. */
void dynem__sh_eval_unit(int bands, double x, double y, double z, double* out);

#endif
