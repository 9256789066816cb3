"""Which names generated C may carry: C identifiers that clash with nothing a program links.

A controller named NAME defines the external functions ``NAME``, ``NAME_init``,
``NAME_init_from_ref``, ``NAME_step`` and ``NAME_selftest``, the type ``NAME_state``, the
macros ``UPPER_OK``, ``UPPER_ERR_*`` and ``UPPER_SELFTEST_MAIN`` (UPPER = NAME in capitals),
the include guard ``FLATCTL_NAME_H`` and file-local helpers ``NAME_*``. A name is refused
when any of these

- is a C99/C11/C23 or C++ keyword;
- is a macro of a header the generated C includes (<float.h>, <math.h>, <stdint.h>,
  <string.h>, the self-test's <stdio.h>) or that a program beside it commonly includes
  (<signal.h>, <locale.h>, <errno.h> with POSIX's E* codes), as glibc, newlib and
  avr-libc define them, or a compiler's predefined macro (``linux``, ``unix`` in GNU
  modes): :data:`flatctl._c._header_macros.HEADER_MACROS`, built from the headers
  themselves by ``tools/header_macros.py``;
- is a target name CMake reserves (``all``, ``clean``, ``help``, ``install``, ``test``,
  ``package``, ``depend``, ...) for NAME, NAME_test or NAME_selftest, or ``m`` (the kit
  links each controller to libm as ``m``);
- is a name of the C99/C11 standard library (every header, the ``f``/``l`` variants of
  libm), a common POSIX or BSD name (``read``, ``index``, ``y0``, ``gamma``, ...) or an
  Arduino core name (PlatformIO builds the kit with it: ``min``, ``map``, ``delay``);
- falls in a name space the C standard reserves for future library functions with
  external linkage (C99 7.26, C11 7.31: ``is``/``to``/``str``/``mem``/``wcs`` followed by
  a lowercase letter, ``atomic_``, ``cnd_``, ``mtx_``, ``thrd_``, ``tss_``,
  ``int..._t``), or ends in ``_t`` (reserved by POSIX);
- could equal a symbol of *another* generated controller: NAME must not end with a
  suffix the generator appends (``_step``, ``_init``, ``_state``, ``_test``, ``_ok``,
  ``_h``, ...), so the symbols of two different names never coincide, and ``library``
  (the kit's ``library.json``) is taken;
- is longer than 63 characters (the significant length C99 guarantees for internal
  identifiers and macros; :data:`MAX_NAME` keeps the longest derived one within it).

C99 guarantees only 31 significant characters for *external* identifiers; every
toolchain in use today keeps far more, so flatctl does not enforce it. The macro name
spaces the standard reserves for future headers (``E`` + capital for <errno.h>, ``SIG``,
``LC_``, ``FE_``, ...) are checked against the names in use today only: an upper-case NAME
starting with ``E`` (``ESTIMATOR_OK``) would otherwise be refused for a clash that needs
a future errno.h to define exactly that macro. The include guard
holds NAME verbatim, so ``Pose`` and ``POSE`` have distinct guards (their return-code
macros are then identical redefinitions, which C allows).
"""

from __future__ import annotations

import re

from ..errors import CodegenError
from ._header_macros import HEADER_MACROS

__all__ = ["DERIVED_SUFFIXES", "MAX_NAME", "check_identifier", "include_guard"]

_IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")

#: C89-C23 and C++ keywords (the header is usable from C++ through extern "C").
_KEYWORDS = frozenset("""
auto break case char const continue default do double else enum extern float for goto if
inline int long register restrict return short signed sizeof static struct switch typedef
union unsigned void volatile while bool true false alignas alignof constexpr nullptr
static_assert thread_local typeof typeof_unqual asm and and_eq bitand bitor catch char8_t
char16_t char32_t class compl concept consteval constinit const_cast co_await co_return
co_yield decltype delete dynamic_cast explicit export friend module mutable namespace new
noexcept not not_eq operator or or_eq private protected public reinterpret_cast requires
static_cast template this throw try typeid typename using virtual wchar_t xor xor_eq
noreturn complex imaginary
""".split())  # noqa: SIM905

#: libm functions of C99/C11 <math.h>; each also in its float (f) and long double (l) form.
_LIBM = """
acos asin atan atan2 cos sin tan acosh asinh atanh cosh sinh tanh exp exp2 expm1 frexp
ilogb ldexp log log10 log1p log2 logb modf scalbn scalbln cbrt fabs hypot pow sqrt erf erfc
lgamma tgamma ceil floor nearbyint rint lrint llrint round lround llround trunc fmod
remainder remquo copysign nan nextafter nexttoward fdim fmax fmin fma
""".split()  # noqa: SIM905
#: <complex.h> functions, also with f and l suffixes.
_COMPLEX = """
cabs cacos cacosh carg casin casinh catan catanh ccos ccosh cexp cimag clog conj cpow cproj
creal csin csinh csqrt ctan ctanh
""".split()  # noqa: SIM905

#: The rest of the C99/C11 library: functions, types, objects and macros of every header.
_LIBC = frozenset("""
main assert NDEBUG I CMPLX
isalnum isalpha isblank iscntrl isdigit isgraph islower isprint ispunct isspace isupper
isxdigit tolower toupper errno EDOM EILSEQ ERANGE
fenv_t fexcept_t feclearexcept fegetexceptflag feraiseexcept fesetexceptflag fetestexcept
fegetround fesetround fegetenv feholdexcept fesetenv feupdateenv FE_DFL_ENV
DECIMAL_DIG FLT_EVAL_METHOD FLT_RADIX FLT_ROUNDS
imaxdiv_t imaxabs imaxdiv strtoimax strtoumax wcstoimax wcstoumax
CHAR_BIT CHAR_MAX CHAR_MIN INT_MAX INT_MIN LONG_MAX LONG_MIN LLONG_MAX LLONG_MIN MB_LEN_MAX
SCHAR_MAX SCHAR_MIN SHRT_MAX SHRT_MIN UCHAR_MAX UINT_MAX ULONG_MAX ULLONG_MAX USHRT_MAX
lconv setlocale localeconv
float_t double_t HUGE_VAL HUGE_VALF HUGE_VALL INFINITY NAN MATH_ERRNO MATH_ERREXCEPT
math_errhandling fpclassify isfinite isinf isnan isnormal signbit isgreater isgreaterequal
isless islessequal islessgreater isunordered
jmp_buf setjmp longjmp sig_atomic_t signal raise
va_list va_arg va_copy va_end va_start
kill_dependency memory_order
ptrdiff_t size_t max_align_t NULL offsetof
intmax_t uintmax_t intptr_t uintptr_t
FILE fpos_t stdin stdout stderr remove rename tmpfile tmpnam fclose fflush fopen freopen
setbuf setvbuf fprintf fscanf printf scanf snprintf sprintf sscanf vfprintf vfscanf
vprintf vscanf vsnprintf vsprintf vsscanf fgetc fgets fputc fputs getc getchar gets putc
putchar puts ungetc fread fwrite fgetpos fseek fsetpos ftell rewind clearerr feof ferror
perror BUFSIZ EOF FILENAME_MAX FOPEN_MAX L_tmpnam SEEK_CUR SEEK_END SEEK_SET TMP_MAX
div_t ldiv_t lldiv_t atof atoi atol atoll strtod strtof strtold strtol strtoll strtoul
strtoull rand srand aligned_alloc calloc free malloc realloc abort atexit at_quick_exit
exit getenv quick_exit system bsearch qsort abs labs llabs div ldiv lldiv mblen mbtowc
wctomb mbstowcs wcstombs EXIT_FAILURE EXIT_SUCCESS MB_CUR_MAX RAND_MAX
memcpy memmove strcpy strncpy strcat strncat memcmp strcmp strcoll strncmp strxfrm memchr
strchr strcspn strpbrk strrchr strspn strstr strtok memset strerror strlen
once_flag call_once ONCE_FLAG_INIT TSS_DTOR_ITERATIONS
clock_t time_t tm timespec clock difftime mktime time timespec_get asctime ctime gmtime
localtime strftime CLOCKS_PER_SEC TIME_UTC
mbrtoc16 c16rtomb mbrtoc32 c32rtomb
wint_t mbstate_t fwprintf fwscanf swprintf swscanf vfwprintf vfwscanf vswprintf vswscanf
vwprintf vwscanf wprintf wscanf fgetwc fgetws fputwc fputws fwide getwc getwchar putwc
putwchar ungetwc btowc wctob mbsinit mbrlen mbrtowc wcrtomb mbsrtowcs wcsrtombs wmemchr
wmemcmp wmemcpy wmemmove wmemset WEOF WCHAR_MAX WCHAR_MIN
wctrans_t wctype_t iswalnum iswalpha iswblank iswcntrl iswdigit iswgraph iswlower iswprint
iswpunct iswspace iswupper iswxdigit iswctype towlower towupper towctrans wctrans wctype
""".split()) | {f + s for f in _LIBM + _COMPLEX for s in ("", "f", "l")}  # noqa: SIM905

#: Common POSIX, BSD and GNU names (libc and libm) that clash at link time or in headers.
_POSIX = frozenset("""
read write open close creat lseek pread pwrite dup dup2 pipe fork vfork execl execle execlp
execv execve execvp wait waitpid kill sleep usleep nanosleep alarm pause getpid getppid
getuid geteuid getgid getegid setuid setgid chdir fchdir getcwd mkdir rmdir link unlink
symlink readlink stat fstat lstat chmod fchmod chown fchown umask access truncate ftruncate
fsync fdatasync sync ioctl fcntl mmap munmap mprotect msync select poll socket bind listen
accept connect send recv sendto recvfrom shutdown setsockopt getsockopt isatty ttyname
sysconf pathconf environ getopt optarg optind opterr optopt getline getdelim strdup strndup
strtok_r strerror_r strsep strcasecmp strncasecmp index rindex bcmp bcopy bzero ffs
random srandom drand48 erand48 lrand48 mrand48 srand48 setenv unsetenv putenv mkstemp
mkdtemp realpath basename dirname fileno fdopen popen pclose syslog openlog closelog crypt
encrypt sigaction sigemptyset sigfillset sigaddset sigdelset sigprocmask sigsuspend
clock_gettime clock_settime clock_getres gettimeofday times uname timer_create
y0 y1 yn j0 j1 jn gamma drem finite significand scalb sincos exp10 pow10 lgamma_r
M_E M_LOG2E M_LOG10E M_LN2 M_LN10 M_PI M_PI_2 M_PI_4 M_1_PI M_2_PI M_2_SQRTPI M_SQRT2
M_SQRT1_2 MAXFLOAT
""".split())  # noqa: SIM905

#: The Arduino core (PlatformIO builds the kit against it; several are function-like macros).
_ARDUINO = frozenset("""
setup loop delay delayMicroseconds millis micros pinMode digitalWrite digitalRead
analogRead analogWrite analogReference map min max constrain sq radians degrees
randomSeed bit bitRead bitWrite bitSet bitClear lowByte highByte word byte boolean yield
interrupts noInterrupts attachInterrupt detachInterrupt tone noTone pulseIn shiftIn
shiftOut Serial String HIGH LOW INPUT OUTPUT INPUT_PULLUP LED_BUILTIN PI HALF_PI TWO_PI
DEG_TO_RAD RAD_TO_DEG EULER
""".split())  # noqa: SIM905

#: Target names CMake reserves (Makefile, Ninja and Visual Studio generators; the kit's
#: add_library(NAME ...) would clash), and ``m``: the kit links every controller to libm
#: as ``m``, so a controller named m would link to itself.
_CMAKE = frozenset("""
all clean help install test package package_source depend edit_cache rebuild_cache
list_install_components install_strip install_local ALL_BUILD ZERO_CHECK RUN_TESTS INSTALL
PACKAGE m
""".split())  # noqa: SIM905

#: Name spaces the C standard reserves for future library names with external linkage.
_FUTURE = (
    (re.compile(r"^(is|to)[a-z]"), "C99 7.26.2 / C11 7.31.2 (<ctype.h>, <wctype.h>)"),
    (re.compile(r"^(str|mem|wcs)[a-z]"), "C99 7.26.10-11 / C11 7.31.12-13 (<stdlib.h>, "
                                          "<string.h>, <wchar.h>)"),
    (re.compile(r"^(atomic|memory_order|cnd|mtx|thrd|tss)_[a-z]"),
     "C11 7.31.8, 7.31.15 (<stdatomic.h>, <threads.h>)"),
    (re.compile(r"^u?int[A-Za-z0-9_]*_t$"), "C99 7.26.8 / C11 7.31.10 (<stdint.h>)"),
    (re.compile(r"_t$"), "POSIX (names ending in _t)"),
)

#: Suffixes appended to NAME for external functions, types, macros, files and helpers.
DERIVED_SUFFIXES = ("_step", "_init", "_init_from_ref", "_from_ref", "_state", "_selftest",
                    "_selftest_main", "_test", "_ok", "_err_null", "_err_state", "_err_ref",
                    "_err_memory", "_err_dt", "_err_range", "_h", "_law0", "_law1",
                    "_start", "_bad", "_bad_n", "_nan", "_vector", "_vectors", "_close",
                    "_needs_ieee_double", "_needs_ieee_float")
#: Suffixes of the macros (appended to NAME in capitals).
_MACRO_SUFFIXES = ("_ok", "_err_null", "_err_state", "_err_ref", "_err_memory", "_err_dt",
                   "_err_range", "_selftest_main")
_GUARD = "FLATCTL_{}_H"
#: Longest accepted NAME: every derived identifier stays within 63 characters.
MAX_NAME = 63 - max(len(s) for s in (*DERIVED_SUFFIXES, _GUARD.format("")))


def include_guard(name: str) -> str:
    """The include guard of ``NAME.h``: NAME verbatim, so unique per name (case too)."""
    return _GUARD.format(name)


def _suggest(name: str) -> str:
    return (f"e.g. 'ctl_{name.lower()}'" if len(name) + 4 <= MAX_NAME
            else "e.g. 'pose_controller'")


def _reserved(ident: str) -> str | None:
    """Why ``ident`` is reserved (a phrase), or None."""
    if ident in _KEYWORDS:
        return "a C or C++ keyword"
    if ident in HEADER_MACROS:
        return ("a macro of the C headers the generated C or a program beside it includes "
                "(<math.h>, <float.h>, <stdint.h>, <string.h>, <stdio.h>, <signal.h>, "
                "<locale.h>, <errno.h>, or the compiler's own)")
    if ident in _LIBC:
        return "a name of the C standard library"
    if ident in _POSIX:
        return "a common POSIX/BSD library name"
    if ident in _ARDUINO:
        return "a name of the Arduino core (PlatformIO)"
    for pattern, where in _FUTURE:
        if pattern.search(ident):
            return f"in a name space reserved by {where}"
    return None


def check_identifier(name: object, what: str = "name", *, derived: bool = True) -> str:
    """``name`` if generated C may use it, else a CodegenError naming the clash and a fix.

    ``derived=False`` checks one identifier as it is (a struct field, say), without the
    symbols the generator derives from a controller's name.

    Examples
    --------
    >>> check_identifier("pose_controller")
    'pose_controller'
    >>> try:
    ...     check_identifier("sqrtf")
    ... except CodegenError as exc:
    ...     print(str(exc)[:65])
    'sqrtf' cannot be the name: 'sqrtf' is a name of the C standard l
    """
    if not isinstance(name, str) or not _IDENT.match(name) or "__" in name:
        raise CodegenError(f"{name!r} cannot be the {what}: expected a C identifier (a letter, "
                           "then letters, digits or single underscores). Fix: e.g. "
                           "'pose_controller'.")
    if not derived:
        why = _reserved(name)
        if why:
            raise CodegenError(f"{name!r} cannot be the {what}: it is {why}. Fix: rename it, "
                               f"{_suggest(name)}.")
        return name
    if len(name) > MAX_NAME:
        raise CodegenError(f"{name!r} cannot be the {what}: it has {len(name)} characters; at "
                           f"most {MAX_NAME} keep every derived symbol (e.g. {name}_init_from_"
                           "ref) within the 63 significant characters C99 guarantees. Fix: a "
                           "shorter name.")
    low = name.lower()
    ending = next((s for s in DERIVED_SUFFIXES if low.endswith(s)), None)
    if ending or low == "library":
        clash = (f"it ends with {ending!r}, a suffix the generator appends, so its symbols "
                 f"could equal those of a controller named {name[:-len(ending)]!r}"
                 if ending else "library.json is the kit's PlatformIO manifest")
        raise CodegenError(f"{name!r} cannot be the {what}: {clash}. Fix: choose another, "
                           f"e.g. '{name[:-len(ending)] if ending else name}_ctl'.")
    if low.startswith("casadi"):
        raise CodegenError(f"{name!r} cannot be the {what}: names starting with 'casadi' are "
                           "CasADi's own symbols. Fix: choose another, e.g. 'pose_controller'.")
    targets = [t for t in (name, name + "_test", name + "_selftest") if t in _CMAKE]
    if targets:
        raise CodegenError(f"{name!r} cannot be the {what}: the kit's CMake target "
                           f"{targets[0]!r} is a name CMake reserves or the kit's link to "
                           f"libm ('m'). Fix: a prefix, {_suggest(name)}.")
    derived_names = [name, *(name + s for s in DERIVED_SUFFIXES)]
    derived_names += [(name + s).upper() for s in _MACRO_SUFFIXES]
    for ident in derived_names:
        why = _reserved(ident)
        if why:
            shown = "'" + name + "'" if ident == name else f"the derived symbol {ident!r}"
            raise CodegenError(f"{name!r} cannot be the {what}: {shown} is {why}. Fix: "
                               f"choose another, {_suggest(name)}.")
    return name
