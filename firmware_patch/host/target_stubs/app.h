/* Declarations only, for the CI cross-compile of the adapter without a firmware checkout. */
#ifndef HGDO_STUB_APP_H
#define HGDO_STUB_APP_H
void appMain(void);
#endif
