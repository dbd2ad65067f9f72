/* A minimal Bladed-style DISCON controller used by tests/control/test_discon.py (compiled there with the system C
 * compiler): it holds the measured generator torque (record 23) and blade-1 pitch (record 4) and returns NaN as the
 * pitch demand from t >= 1 s, so the test sees a real library return a non-finite demand. */
#include <math.h>
#include <string.h>

void DISCON(float *avrSWAP, int *aviFAIL, const char *accINFILE, char *avcOUTNAME, char *avcMSG) {
    (void)accINFILE;
    (void)avcOUTNAME;
    *aviFAIL = 0;
    avcMSG[0] = '\0';
    float t = avrSWAP[1];
    avrSWAP[46] = avrSWAP[22];                       /* record 47: demanded torque = measured */
    float pitch = t >= 1.0f ? NAN : avrSWAP[3];      /* record 4: blade-1 pitch */
    avrSWAP[41] = avrSWAP[42] = avrSWAP[43] = pitch; /* records 42-44 */
}
