#!/usr/bin/env python3
"""Derive the RGB reflectances and emission of scenes/cornell-box.mtl from Cornell University's
published spectral measurements of the Cornell box (reflectances at 400..700 nm every 4 nm, the
light's emission at 400, 500, 600, 700 nm).

Method (documented in docs/scene-format.md):
  * spectra are piecewise linear between the published samples, integrated over 400..700 nm at
    1 nm steps (the range of the data);
  * CIE 1931 2-degree colour-matching functions from the multi-lobe Gaussian fit of Wyman, Sloan
    and Shirley (2013, JCGT 2(2));
  * XYZ -> linear Rec. 709 / sRGB primaries with the standard matrix;
  * the light's RGB is normalised so that a constant spectrum of 1 maps to (1, 1, 1);
  * a reflectance's RGB is taken under the box's own light L:
        rho_c = RGB(rho * L)_c / RGB(L)_c,
    so that rho_rgb * L_rgb equals the spectral result for light reflected once.

Run: python3 scenes/derive_cornell_rgb.py   (standard library only)
"""

import math

WAVELENGTHS = list(range(400, 701, 4))
WHITE = [0.343, 0.445, 0.551, 0.624, 0.665, 0.687, 0.708, 0.723, 0.715, 0.710, 0.745, 0.758,
         0.739, 0.767, 0.777, 0.765, 0.751, 0.745, 0.748, 0.729, 0.745, 0.757, 0.753, 0.750,
         0.746, 0.747, 0.735, 0.732, 0.739, 0.734, 0.725, 0.721, 0.733, 0.725, 0.732, 0.743,
         0.744, 0.748, 0.728, 0.716, 0.733, 0.726, 0.713, 0.740, 0.754, 0.764, 0.752, 0.736,
         0.734, 0.741, 0.740, 0.732, 0.745, 0.755, 0.751, 0.744, 0.731, 0.733, 0.744, 0.731,
         0.712, 0.708, 0.729, 0.730, 0.727, 0.707, 0.703, 0.729, 0.750, 0.760, 0.751, 0.739,
         0.724, 0.730, 0.740, 0.737]
GREEN = [0.092, 0.096, 0.098, 0.097, 0.098, 0.095, 0.095, 0.097, 0.095, 0.094, 0.097, 0.098,
         0.096, 0.101, 0.103, 0.104, 0.107, 0.109, 0.112, 0.115, 0.125, 0.140, 0.160, 0.187,
         0.229, 0.285, 0.343, 0.390, 0.435, 0.464, 0.472, 0.476, 0.481, 0.462, 0.447, 0.441,
         0.426, 0.406, 0.373, 0.347, 0.337, 0.314, 0.285, 0.277, 0.266, 0.250, 0.230, 0.207,
         0.186, 0.171, 0.160, 0.148, 0.141, 0.136, 0.130, 0.126, 0.123, 0.121, 0.122, 0.119,
         0.114, 0.115, 0.117, 0.117, 0.118, 0.120, 0.122, 0.128, 0.132, 0.139, 0.144, 0.146,
         0.150, 0.152, 0.157, 0.159]
RED = [0.040, 0.046, 0.048, 0.053, 0.049, 0.050, 0.053, 0.055, 0.057, 0.056, 0.059, 0.057,
       0.061, 0.061, 0.060, 0.062, 0.062, 0.062, 0.061, 0.062, 0.060, 0.059, 0.057, 0.058,
       0.058, 0.058, 0.056, 0.055, 0.056, 0.059, 0.057, 0.055, 0.059, 0.059, 0.058, 0.059,
       0.061, 0.061, 0.063, 0.063, 0.067, 0.068, 0.072, 0.080, 0.090, 0.099, 0.124, 0.154,
       0.192, 0.255, 0.287, 0.349, 0.402, 0.443, 0.487, 0.513, 0.558, 0.584, 0.620, 0.606,
       0.609, 0.651, 0.612, 0.610, 0.650, 0.638, 0.627, 0.620, 0.630, 0.628, 0.642, 0.639,
       0.657, 0.639, 0.635, 0.642]
LIGHT_WAVELENGTHS = [400, 500, 600, 700]
LIGHT_EMISSION = [0.0, 8.0, 15.6, 18.4]
LIGHT_REFLECTANCE = 0.78

assert len(WHITE) == len(GREEN) == len(RED) == len(WAVELENGTHS) == 76


def piecewise_linear(xs, ys):
    def f(x):
        for i in range(len(xs) - 1):
            if xs[i] <= x <= xs[i + 1]:
                t = (x - xs[i]) / (xs[i + 1] - xs[i])
                return ys[i] + t * (ys[i + 1] - ys[i])
        raise ValueError(x)
    return f


def g(lam, mu, s1, s2):
    t = (lam - mu) / (s1 if lam < mu else s2)
    return math.exp(-0.5 * t * t)


def cmf(lam):
    x = 1.056 * g(lam, 599.8, 37.9, 31.0) + 0.362 * g(lam, 442.0, 16.0, 26.7) \
        - 0.065 * g(lam, 501.1, 20.4, 26.2)
    y = 0.821 * g(lam, 568.8, 46.9, 40.5) + 0.286 * g(lam, 530.9, 16.3, 31.1)
    z = 1.217 * g(lam, 437.0, 11.8, 36.0) + 0.681 * g(lam, 459.0, 26.0, 13.8)
    return x, y, z


XYZ_TO_RGB = [[3.2404542, -1.5371385, -0.4985314],
              [-0.9692660, 1.8760108, 0.0415560],
              [0.0556434, -0.2040259, 1.0572252]]


def rgb_of(spectrum):
    xyz = [0.0, 0.0, 0.0]
    for lam in range(400, 701):
        s = spectrum(lam)
        for k, c in enumerate(cmf(lam)):
            xyz[k] += s * c
    return [sum(XYZ_TO_RGB[r][k] * xyz[k] for k in range(3)) for r in range(3)]


def main():
    light = piecewise_linear(LIGHT_WAVELENGTHS, LIGHT_EMISSION)
    unit = rgb_of(lambda lam: 1.0)
    light_rgb = rgb_of(light)
    emission = [light_rgb[c] / unit[c] for c in range(3)]
    print("light emission Ke: %.4f %.4f %.4f" % tuple(emission))
    for name, data in [("white", WHITE), ("green", GREEN), ("red", RED)]:
        rho = piecewise_linear(WAVELENGTHS, data)
        lit = rgb_of(lambda lam: rho(lam) * light(lam))
        kd = [lit[c] / light_rgb[c] for c in range(3)]
        flat = rgb_of(rho)
        kd_e = [flat[c] / unit[c] for c in range(3)]
        print("%-5s Kd (under the light): %.4f %.4f %.4f   (under equal energy: %.4f %.4f %.4f)"
              % ((name,) + tuple(kd) + tuple(kd_e)))
    print("light Kd: %.2f (flat)" % LIGHT_REFLECTANCE)


if __name__ == "__main__":
    main()
